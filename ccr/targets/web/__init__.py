"""The simulator page: the show from above and from the audience, forwards, backwards, slow and fast.

``ccr view SCRIPT_OR_PLAN`` (``command.py``) compiles the show (``show.py``), turns the plan into the
page's compact form (``payload.py``), serves it with the page (``index.html``, ``view.js``) on
127.0.0.1 (``server.py``) and recompiles on every save. See ``docs/view.md``.
"""

"""Not implemented yet: the self-contained simulator page (forwards, backwards, slow, fast; from
above and from the audience)."""

"""Not implemented yet: wheel-table export, the on-robot player (Python 3.5, standard library and
python-ev3dev2) and the conductor that releases barriers over an authenticated link."""

"""Not implemented yet: closed-loop execution of a plan on a differential-drive plant model
(motor lag, slip, noise) with the same tracking controller the EV3 player runs."""

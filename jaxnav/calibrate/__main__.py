"""``python -m jaxnav.calibrate``."""

from jaxnav.calibrate.job import main

main()

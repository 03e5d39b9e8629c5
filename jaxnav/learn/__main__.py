"""``python -m jaxnav.learn``."""

from jaxnav.learn.job import main

main()

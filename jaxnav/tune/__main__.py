"""``python -m jaxnav.tune``."""

from jaxnav.tune.job import main

main()

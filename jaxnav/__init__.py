"""jaxnav: multirobot adaptive navigation (McDonald, Kitts & Neumann 2019) as pure JAX."""

# Runs are kept in their directories only (python -m jaxnav.runs lists and compares them).
kind: none
uri: null
experiment: jaxnav

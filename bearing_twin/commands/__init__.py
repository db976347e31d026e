"""Sub-commands of ``bearing-twin``; see bearing_twin/cli.py."""

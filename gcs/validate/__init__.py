"""Flying a plan in the SITL, judging the flight, its figures."""

"""Groovebench: the comparison pipeline and the command line."""

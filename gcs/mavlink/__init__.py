"""Talking to a vehicle: connection strings, the link, transfers, parameters, flying."""

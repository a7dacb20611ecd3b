"""Pictures and drawings made from the method's results."""

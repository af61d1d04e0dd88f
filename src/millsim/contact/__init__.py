"""Contact detection, contact laws and the force loop."""

"""nn-rendezvous: world package."""

"""nn-rendezvous: deploy package."""

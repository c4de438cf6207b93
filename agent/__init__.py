"""nn-rendezvous: agent package."""

"""nn-rendezvous: uav_bridge package."""

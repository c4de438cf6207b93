"""The contract between nn-rendezvous processes: configuration errors, key expressions,
message types and their codec, Zenoh session options, and network impairment.

Nothing here knows about dynamics or the protocol's math.
"""

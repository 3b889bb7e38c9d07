"""RMAE: the intersensory autoencoder and its algorithms on plain arrays (no zenoh, no MuJoCo)."""

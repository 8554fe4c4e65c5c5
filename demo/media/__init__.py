"""Pictures and videos of episodes: the Fig. 3-style plot and the demo video."""

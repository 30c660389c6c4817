"""Who is playing? Tell players apart by their clones' likelihoods, and compare them by cross-imitation."""

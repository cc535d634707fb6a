"""Training the spine policy (and the pure-RL baselines) in the twin; needs the ``train`` extra."""

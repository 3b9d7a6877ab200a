"""CAU prediction models (ChoreoNet and its baselines), one subpackage per model family."""

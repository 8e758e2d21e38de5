"""The learning stages (train, evaluate): torch lives here and nowhere in generation."""

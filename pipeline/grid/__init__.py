"""The 3x3 grid of screen regions and the routes through it: where, with no words and no physics."""

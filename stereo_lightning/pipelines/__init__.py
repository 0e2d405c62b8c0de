"""Jobs that compose the public commands (render, fit, predict, classical, evaluate) as child
processes: each finished step is kept, so a killed job continues where it stopped."""

"""The performance gate: paired samples of the baseline and the working tree,
per-figure tolerances from measured noise, and the gate's own power study."""

"""The performance gate: timing workers of the baseline and the working tree taking turns,
per-figure tolerances from A/A noise, and the gate's own power study."""

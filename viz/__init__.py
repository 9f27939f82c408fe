"""Recording and plots: rerun .rrd streams and learning curves (arrives with its issue)."""

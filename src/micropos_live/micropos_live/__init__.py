"""micropos_live: the live view, the graph's topics served to Foxglove (pure bookkeeping and its node)."""

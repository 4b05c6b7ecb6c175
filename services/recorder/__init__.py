"""Recording and replay: MCAP files that open in Foxglove and republish on the bus with their original timing."""

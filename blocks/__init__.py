"""fmuloop block library: the block contract and one module per block family."""

"""What this machine can do (its CPU's native precisions) and the benchmark records that
say which machine measured them."""

"""Writers at the edge of the pipeline: they only read the data handed to them."""

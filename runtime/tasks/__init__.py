"""One module per runtime task."""

"""One module per DVC stage. Each reads ``params.yaml``, owns one output folder and writes it whole."""

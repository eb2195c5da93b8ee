"""Pure safety logic: sensor watchdogs and the flow-ratio limiter (no I/O)."""

"""Hardware drivers: pure codecs (Xsens framing, CAN/DBC) and their transport adapters
(pyserial reader, python-can over Zenoh). The codecs do no I/O."""

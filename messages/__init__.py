"""Wire definitions of the MEDUSA stack: the MAVLink dialect (medusa.xml, its generated module
medusa_dialect.py and the loader dialect.py) and the other wires' codecs. See README.md."""

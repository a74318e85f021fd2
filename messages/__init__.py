"""Wire definitions of the MEDUSA stack: the MAVLink dialect (medusa.xml, its generated module
medusa_dialect.py and the loader dialect.py), the other wires' codecs, and the files, units and
ports the vehicle, the ground tool and the launcher share. See README.md."""

"""The twin held against independent models and real robots: ``pcc`` (settled shapes
against the PCC statics), ``rods`` (SoRoSim Cosserat rods), ``measured`` and ``replay``
(recordings of real position-driven TDCRs, replayed on three models)."""

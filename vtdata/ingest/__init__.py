"""Files -> datasets, without the simulator: raw MCAP logs (:mod:`~vtdata.ingest.rawlog`), timestamp
alignment (:mod:`~vtdata.ingest.sync`), ``vtdata convert`` (:mod:`~vtdata.ingest.convert`) and real-rig
ROS 2 recordings (``vtdata import-rig``, :mod:`~vtdata.ingest.rig`)."""

"""
Database files: the file format (:mod:`.storage`) and the on-disk cache (:mod:`.db_cache`).

* :mod:`.storage`: atomic, digested, fingerprinted save and load of the CSR
  label store (what :meth:`cellmap_planner.ParetoDatabase.save` and
  :meth:`~cellmap_planner.ParetoDatabase.load` use), and the name of the
  temporary file a save writes before its rename (:func:`.storage.is_temp_name`);
* :mod:`.db_cache`: a size-bounded directory of saved databases named by
  their fingerprints (the node's ``database_cache_dir``).

The file format sits below the database facade, the cache above it, so this
package imports neither module here: import the one you need.
"""

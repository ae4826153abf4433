"""Figure drivers behind the scripts in scripts/ (``fig_*.py``, ``tf_mesh.py``,
``contact_sections.py``, ``quality_compare.py``): each module reads run folders or tables,
writes its figure and JSON summary; the scripts only parse their flags."""

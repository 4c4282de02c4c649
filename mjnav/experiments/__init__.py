"""The paper's experiments behind ``mjnav experiment NAME``: one module per experiment
(``table2`` .. ``table5``, ``plants``), the pieces they share (`common`), the paper's numbers as
data (`paper`) and the command's registry (`command`)."""

"""The mill: its shell and charge (``geometry``), their settling and the run they make
(``settling``), and what mill people measure of it (``observers``)."""

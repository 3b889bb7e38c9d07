"""The paper's arm experiments on the arm5 twin (``rmae experiment arm5``)."""

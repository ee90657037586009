# Tests of drivers/: one executable per component.

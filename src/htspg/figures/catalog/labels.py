"""The legend labels that several families of figures share."""

FAMILY_LABELS = {
    "gaussian": "Gaussian",
    "cauchy": "Cauchy",
    "laplace": "Laplace",
    "student-t": "Student-t (ν=2)",
    "logistic": "Logistic",
    "gen-gaussian": "Gen. Gaussian (β=1.5)",
    "gumbel": "Gumbel",
}
#: the SB3 PPO policies of ``peers-heavy-tailed`` and ``beyond-paper``: SB3's own Gaussian,
#: and two htspg families
PPO_FAMILIES = {
    "gaussian": "PPO (SB3, Gaussian)",
    "cauchy": "PPO (htspg.sb3, Cauchy)",
    "student-t": "PPO (htspg.sb3, Student-t ν=2)",
}

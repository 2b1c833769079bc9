"""Hunt-Crossley damping factor: the exact chi*v_in for a restitution e against published forms.

    python experiments/hunt_crossley_chi.py [--out experiments/results]

The restitution of F = K delta^n (1 + chi delta') depends only on chi*v_in (n = 3/2 here);
`jd.chi_for_restitution` inverts the computed relation exactly. Writes hunt_crossley_chi.json
(records: e, exact, hunt_crossley_1975 = 3(1-e)/2, lankarani_nikravesh_1990 = 3(1-e^2)/4,
flores_2011 = 8(1-e)/(5e), each chi*v_in) and prints the table with relative errors.
"""

import jaxdamper as jd
from _common import parser, save_json

FORMS = {
    "hunt_crossley_1975": lambda e: 1.5 * (1 - e),
    "lankarani_nikravesh_1990": lambda e: 0.75 * (1 - e**2),
    "flores_2011": lambda e: 8 * (1 - e) / (5 * e),
}


def main(out):
    rows = []
    for e in (0.95, 0.9, 0.8, 0.6, 0.4, 0.2):
        row = {"e": e, "exact": jd.chi_for_restitution(e, 1.0)}
        row.update({k: f(e) for k, f in FORMS.items()})
        rows.append(row)
        errs = ", ".join(f"{k} {row[k]:.4f} ({(row[k] - row['exact']) / row['exact']:+.0%})" for k in FORMS)
        print(f"e = {e}: exact chi v = {row['exact']:.4f}; {errs}")
    save_json(out, "hunt_crossley_chi.json", rows)


if __name__ == "__main__":
    main(parser(__doc__, quick=False).parse_args().out)

"""The seed's glass spheres in its fluid (ch. 6, table 6-2), as scene fragments the tests share."""

SEED_FLUID = {"density": "0.996 g/cm^3", "viscosity": "8.5 mPa s"}

# spring-dashpot contacts and van der Waals adhesion of table 6-2
SEED_CONTACTS = [
    {"kind": "spring_dashpot", "normal_stiffness": "1 N/m", "restitution": 0.9, "friction": 0.3},
    {"kind": "van_der_waals", "hamaker": 1e-22, "cutoff": "0.4 nm", "outer_range": "20 nm"}]

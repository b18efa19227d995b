"""Cross-validate the paper's closed-form model against Pinocchio and print the errata."""

import tsmc_pin as tp


def main() -> None:
    report = tp.verify(samples=500, seed=0)
    for check in report.checks:
        status = "ok  " if check.passed else "FAIL"
        print(f"{status} {check.max_abs_error:9.2e}  {check.name}")
    print(f"\nmu1 = {report.bounds['mu1']:.4f}, mu2 = {report.bounds['mu2']:.4f}")
    print("\nErrata of the printed eq. (19):")
    for erratum in report.errata:
        if erratum.found == "pinocchio":
            print(f"  {erratum.term:22s} printed {erratum.printed}")
            print(f"  {'':22s} correct {erratum.corrected}")


if __name__ == "__main__":
    main()

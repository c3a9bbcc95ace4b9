/** Assist-as-needed in the plan editor: on or off, what it adapts (support, guidance or both), the success band,
 * the ranges it keeps to and the time per ball that measures success (src/adaptation.ts holds the rules). */
import { Field } from "../components";
import { useT } from "../i18n";
import { aanDefault, num as numOf, pct as pctOf, type AanForm } from "../adaptation";

export function AdaptationFields({ value, onChange, errors }: { value: AanForm; onChange: (v: AanForm) => void; errors: (field: string) => string[] }) {
  const tt = useT();
  const set = (patch: Partial<AanForm>) => onChange({ ...value, ...patch });
  const band = (aanDefault("target_success") as number[] | undefined) ?? [];
  const input = (k: keyof AanForm, placeholder: string, label: string) => ({ id, describedBy, invalid }: { id: string; describedBy?: string; invalid: boolean }) => (
    <input id={id} aria-describedby={describedBy} aria-invalid={invalid || undefined} aria-label={label} inputMode="decimal" placeholder={placeholder} value={value[k] as string} onInput={(e) => set({ [k]: e.currentTarget.value } as Partial<AanForm>)} />
  );
  return (
    <fieldset class="subgroup adaptation" data-testid="adaptation">
      <legend>{tt("aan")}</legend>
      <label class="check">
        <input type="checkbox" checked={value.on} onChange={(e) => set({ on: e.currentTarget.checked })} data-testid="adaptation-on" /> {tt("aan_on")}
      </label>
      <p class="hint">{tt("aan_help")}</p>
      {value.on ? (
        <>
          <div class="field" data-field="adaptation">
            <span class="label">{tt("aan_adapts")}</span>
            <label class="check">
              <input type="checkbox" checked={value.support} onChange={(e) => set({ support: e.currentTarget.checked })} data-testid="adapt-support" /> {tt("aan_adapt_support")}
            </label>
            <label class="check">
              <input type="checkbox" checked={value.k1} onChange={(e) => set({ k1: e.currentTarget.checked })} data-testid="adapt-k1" /> {tt("aan_adapt_k1")}
            </label>
            {errors("adaptation").length ? <div class="error" role="alert">{errors("adaptation").join(" ")}</div> : null}
          </div>
          <div class="grid4">
            <Field label={tt("aan_ball_time")} name="game.ball_timeout_s" errors={errors("game.ball_timeout_s")} hint={tt("aan_ball_time_help")} required>
              {input("ballTime", "", tt("aan_ball_time"))}
            </Field>
            <Field label={tt("aan_band_lo")} name="adaptation.target_success.lo" errors={errors("adaptation.target_success")} hint={tt("aan_band_help")}>
              {input("lo", pctOf(band[0]), tt("aan_band_lo"))}
            </Field>
            <Field label={tt("aan_band_hi")} name="adaptation.target_success.hi" errors={[]}>
              {input("hi", pctOf(band[1]), tt("aan_band_hi"))}
            </Field>
            <Field label={tt("aan_window")} name="adaptation.window_balls" errors={errors("adaptation.window_balls")}>
              {input("window", numOf(aanDefault("window_balls")), tt("aan_window"))}
            </Field>
            {value.support ? (
              <>
                <Field label={tt("aan_support_min")} name="adaptation.support_pct_min" errors={errors("adaptation.support_pct_min")}>
                  {input("sMin", numOf(aanDefault("support_pct_min")), tt("aan_support_min"))}
                </Field>
                <Field label={tt("aan_support_max")} name="adaptation.support_pct_max" errors={errors("adaptation.support_pct_max")}>
                  {input("sMax", numOf(aanDefault("support_pct_max")), tt("aan_support_max"))}
                </Field>
              </>
            ) : null}
            {value.k1 ? (
              <>
                <Field label={tt("aan_k1_min")} name="adaptation.K1_min" errors={errors("adaptation.K1_min")}>
                  {input("kMin", numOf(aanDefault("K1_min")), tt("aan_k1_min"))}
                </Field>
                <Field label={tt("aan_k1_max")} name="adaptation.K1_max" errors={errors("adaptation.K1_max")}>
                  {input("kMax", numOf(aanDefault("K1_max")), tt("aan_k1_max"))}
                </Field>
              </>
            ) : null}
            <Field label={tt("aan_rate")} name="adaptation.max_rate_per_min" errors={errors("adaptation.max_rate_per_min")}>
              {input("rate", numOf(aanDefault("max_rate_per_min")), tt("aan_rate"))}
            </Field>
          </div>
        </>
      ) : null}
    </fieldset>
  );
}

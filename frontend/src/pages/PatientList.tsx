/** Patient list with search (by name or record number) and paging; the search is kept in the URL. */
import { useEffect, useRef, useState } from "preact/hooks";
import type { Page, Patient } from "../api";
import { api } from "../auth";
import { ErrorBanner, Link, Spinner } from "../components";
import { ageYears, formatDate, formatDateTime, useT, type Key } from "../i18n";
import { navigate, queryParam } from "../router";

const PAGE = 25;

export function PatientList() {
  const tt = useT();
  const [search, setSearch] = useState(queryParam("q") ?? "");
  const [offset, setOffset] = useState(Number(queryParam("offset") ?? 0) || 0);
  const [page, setPage] = useState<Page<Patient> | null>(null);
  const [error, setError] = useState<unknown>(null);
  const [loading, setLoading] = useState(true);
  const seq = useRef(0);
  const first = useRef(true);

  useEffect(() => {
    const my = ++seq.current;
    setLoading(true);
    const timer = setTimeout(async () => {
      try {
        const r = await api.listPatients({ search: search.trim() || undefined, limit: PAGE, offset });
        if (my !== seq.current) return; // a newer search answered first
        setPage(r);
        setError(null);
      } catch (e) {
        if (my === seq.current) setError(e);
      } finally {
        if (my === seq.current) setLoading(false);
      }
      const qs = new URLSearchParams();
      if (search.trim()) qs.set("q", search.trim());
      if (offset) qs.set("offset", String(offset));
      const s = qs.toString();
      history.replaceState(null, "", "/patients" + (s ? "?" + s : ""));
    }, first.current ? 0 : 200); // the first load at once; typing waits for a pause
    first.current = false;
    return () => clearTimeout(timer);
  }, [search, offset]);

  const total = page?.total ?? 0;
  return (
    <section class="page">
      <div class="page-head">
        <h1>{tt("patients")}</h1>
        <Link href="/patients/new" class="btn btn-primary">
          {tt("new_patient")}
        </Link>
      </div>
      <form role="search" class="searchbar" onSubmit={(e) => e.preventDefault()}>
        <label for="patient-search" class="sr-only">
          {tt("search_patients")}
        </label>
        <input
          id="patient-search"
          type="search"
          placeholder={tt("search_patients")}
          value={search}
          onInput={(e) => {
            setSearch(e.currentTarget.value);
            setOffset(0);
          }}
        />
      </form>
      <ErrorBanner error={error} />
      {loading && !page ? <Spinner /> : null}
      {page && page.items.length === 0 ? <p class="empty">{search.trim() ? tt("no_match", { q: search.trim() }) : tt("no_patients")}</p> : null}
      {page && page.items.length > 0 ? (
        <>
          <table class="table patients" aria-busy={loading}>
            <thead>
              <tr>
                <th scope="col">{tt("f_name")}</th>
                <th scope="col">{tt("f_record_number")}</th>
                <th scope="col">{tt("f_birth_date")}</th>
                <th scope="col">{tt("f_sex")}</th>
                <th scope="col">{tt("f_affected_side")}</th>
                <th scope="col">{tt("f_diagnosis")}</th>
                <th scope="col">{tt("f_updated_at")}</th>
              </tr>
            </thead>
            <tbody>
              {page.items.map((p) => {
                const age = ageYears(p.birth_date);
                return (
                  <tr
                    key={p.id}
                    class="clickable"
                    onClick={(e) => {
                      if ((e.target as HTMLElement).closest("a")) return;
                      navigate(`/patients/${p.id}`);
                    }}
                  >
                    <td>
                      <Link href={`/patients/${p.id}`} class="patient-name">
                        {p.name}
                      </Link>
                    </td>
                    <td class="mono">{p.record_number}</td>
                    <td>
                      {formatDate(p.birth_date)}
                      {age !== null ? <span class="muted"> · {tt("years", { n: age })}</span> : null}
                    </td>
                    <td>{p.sex ? tt(`sex_${p.sex}` as Key) : tt("not_set")}</td>
                    <td>{p.affected_side ? tt(`side_${p.affected_side}` as Key) : tt("not_set")}</td>
                    <td class="clip">{p.diagnosis || tt("not_set")}</td>
                    <td class="muted">{formatDateTime(p.updated_at)}</td>
                  </tr>
                );
              })}
            </tbody>
          </table>
          <div class="pager">
            <span>{tt("showing", { from: offset + 1, to: Math.min(offset + PAGE, total), total })}</span>
            <button type="button" class="btn" disabled={offset === 0} onClick={() => setOffset(Math.max(0, offset - PAGE))}>
              {tt("previous")}
            </button>
            <button type="button" class="btn" disabled={offset + PAGE >= total} onClick={() => setOffset(offset + PAGE)}>
              {tt("next")}
            </button>
          </div>
        </>
      ) : null}
    </section>
  );
}

export function LiveSession() {
  return <p>live</p>;
}

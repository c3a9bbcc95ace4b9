export function SessionReview() {
  return <p>review</p>;
}
